"""The project's conventions a packager or a citing author relies on: the licence file matches the
package metadata, `CITATION.cff` is valid Citation File Format 1.2.0 and names the package's
version, and the type-annotation marker ships with the package.

The schema in `tests/data/citation-file-format-1.2.0.schema.json` is the official one of the
Citation File Format project (https://citation-file-format.github.io/1.2.0/schema.json, CC-BY-4.0),
as `cffconvert` 2.0 ships it; it is kept here so that the check runs without a network and without
`cffconvert`, whose pin of jsonschema 3 would hold back the test environment.
"""

import copy
import json
import pathlib
import tomllib

import jsonschema
import pytest
import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
SCHEMA = json.loads(
    (ROOT / "tests" / "data" / "citation-file-format-1.2.0.schema.json").read_text()
)


@pytest.fixture(scope="module")
def citation():
    # CFF dates are YAML timestamps or strings; load without turning them into dates, as the
    # schema wants strings.
    return yaml.load((ROOT / "CITATION.cff").read_text(), Loader=yaml.BaseLoader)


@pytest.fixture(scope="module")
def project():
    return tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]


def _errors(document):
    validator = jsonschema.Draft7Validator(SCHEMA, format_checker=jsonschema.FormatChecker())
    return sorted(e.message for e in validator.iter_errors(document))


def test_citation_file_is_valid_cff_1_2_0(citation):
    assert _errors(citation) == []


def test_the_schema_check_rejects_broken_citations(citation):
    # The check above can fail: the same file without its authors, with a malformed version
    # of the format, or with an unknown licence is refused by the same validator.
    no_authors = copy.deepcopy(citation)
    del no_authors["authors"]
    assert any("'authors' is a required property" in e for e in _errors(no_authors))
    bad_version = {**citation, "cff-version": "1.2"}
    assert _errors(bad_version)
    bad_licence = {**citation, "license": "not-a-licence"}
    assert _errors(bad_licence)


def test_citation_names_this_version_and_licence(citation, project):
    assert citation["version"] == project["version"]
    assert citation["license"] == project["license"]["text"]


def test_licence_file_matches_the_metadata(project):
    text = (ROOT / "LICENSE").read_text()
    assert project["license"]["text"] == "MIT"
    assert text.startswith("MIT License\n")
    assert "Permission is hereby granted, free of charge" in text


def test_the_package_ships_its_type_marker(project):
    import jaxslip

    assert (pathlib.Path(jaxslip.__file__).parent / "py.typed").is_file()
    package_data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"][
        "package-data"
    ]
    assert "py.typed" in package_data["jaxslip"]
