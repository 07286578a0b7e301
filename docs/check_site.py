"""Build the documentation site and look at it in a real browser.

    python docs/check_site.py [--no-build] [--out build/site-check]

Builds the site strictly (`python -m sphinx -W --keep-going -n`) into `build/docs`, serves it on
127.0.0.1 (a free port), and opens in headless Chromium the home page, an API page, a guide with
a chart and a notebook. On each it checks that every image loaded (`naturalWidth > 0`), that the
math rendered (one MathJax `mjx-container` per math element, none left as raw TeX) and that the
console stayed free of errors (and no request failed); then that the site's search finds
"b value". Screenshots go to `build/site-check/` (the top of each page, and its first figure).
Exit status 0 when every check passed, 1 when one failed, 2 when Chromium or Playwright is
missing (it says how to install them).

Chromium is Debian's (`/usr/bin/chromium`), driven by Playwright's Python package through its
executable path: no browser is downloaded (never `playwright install`).
"""

from __future__ import annotations

import argparse
import functools
import http.server
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CHROMIUM = "/usr/bin/chromium"
LAUNCH_ARGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
]
# (name, path in the site, what it is)
PAGES = [
    ("home", "index.html", "the home page"),
    ("api-model", "api/model.html", "an API page (with the model's equation)"),
    ("guide-solvers", "solvers.html", "a guide with charts"),
    ("notebook-quickstart", "notebooks/quickstart.html", "a notebook"),
]
SEARCH = "b value"

_MATHJAX_STARTED = "() => window.MathJax && MathJax.startup && MathJax.startup.promise"
_PAGE_STATE = """async () => {
  if (window.MathJax && MathJax.startup && MathJax.startup.promise) {
    await MathJax.startup.promise;
  }
  const images = [...document.querySelectorAll("img")];
  await Promise.all(images.map(img => img.complete ? null : img.decode().catch(() => null)));
  const body = document.querySelector("article") || document.body;
  return {
    title: document.title,
    images: images.map(img => ({src: img.getAttribute("src"), width: img.naturalWidth})),
    math: document.querySelectorAll(".math").length,
    rendered: document.querySelectorAll("mjx-container").length,
    raw_tex: (body.innerText.match(/\\\\\\(|\\\\\\[|\\$\\$/g) || []).length,
  };
}"""


def missing_browser() -> str | None:
    """What is missing to run the check, with how to install it; None when all is there."""
    lines = []
    if not Path(CHROMIUM).exists():
        lines.append(
            f"Chromium is not installed ({CHROMIUM}): on Debian or Ubuntu, as root, "
            "`apt-get update && apt-get install -y chromium`"
        )
    try:
        import playwright.sync_api  # noqa: F401
    except ImportError:
        lines.append(
            "Playwright's Python package is missing: `python -m pip install -e '.[docs]'` "
            "(it drives the system Chromium; do not run `playwright install`)"
        )
    return "\n".join(lines) or None


def build(out: Path) -> float:
    start = time.perf_counter()
    command = [sys.executable, "-m", "sphinx", "-W", "--keep-going", "-n", "-b", "html"]
    subprocess.run([*command, str(ROOT / "docs"), str(out)], check=True)
    return time.perf_counter() - start


class _QuietHandler(http.server.SimpleHTTPRequestHandler):
    def log_message(self, format, *args):  # the base class names it `format`
        pass


def serve(site: Path) -> http.server.ThreadingHTTPServer:
    handler = functools.partial(_QuietHandler, directory=str(site))
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def check_page(browser, base: str, name: str, path: str, shots: Path) -> list[str]:
    """Open one page; return the problems found (empty: all fine)."""
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    problems = []
    page.on(
        "console",
        lambda message: (
            problems.append(f"console {message.type}: {message.text}")
            if message.type == "error"
            else None
        ),
    )
    page.on("pageerror", lambda error: problems.append(f"page error: {error}"))
    page.on("requestfailed", lambda request: problems.append(f"request failed: {request.url}"))
    page.on(
        "response",
        lambda response: (
            problems.append(f"HTTP {response.status}: {response.url}")
            if response.status >= 400
            else None
        ),
    )
    page.goto(f"{base}/{path}", wait_until="networkidle")
    if page.locator(".math").count():
        try:  # MathJax (1.2 MB) may still be loading after the network went quiet
            page.wait_for_function(_MATHJAX_STARTED, timeout=60_000)
        except Exception:  # noqa: BLE001 (Playwright's timeout: report it as a finding)
            problems.append("math: MathJax did not start within 60 s")
    state = page.evaluate(_PAGE_STATE)
    page.screenshot(path=str(shots / f"{name}.png"))
    broken = [image["src"] for image in state["images"] if image["width"] == 0]
    if broken:
        problems.append(f"images that did not load: {broken}")
    if state["math"] and state["rendered"] < state["math"]:
        problems.append(f"math: {state['rendered']} of {state['math']} elements rendered")
    if state["raw_tex"]:
        problems.append(f"math: {state['raw_tex']} pieces of raw TeX left in the text")
    figures = page.locator("article img")
    if figures.count():
        figures.first.scroll_into_view_if_needed()
        figures.first.screenshot(path=str(shots / f"{name}-figure.png"))
    print(
        f"{name}: {state['title']!r}: {len(state['images'])} images "
        f"({len(broken)} broken), math {state['rendered']}/{state['math']}, "
        f"{len(problems)} problem(s)",
        flush=True,
    )
    page.close()
    return problems


def check_search(browser, base: str, shots: Path) -> list[str]:
    page = browser.new_page(viewport={"width": 1280, "height": 900})
    page.goto(f"{base}/search.html?q={SEARCH.replace(' ', '+')}", wait_until="networkidle")
    results = page.locator("#search-results ul.search li")
    try:
        results.first.wait_for(timeout=30_000)
    except Exception:  # noqa: BLE001 (Playwright's timeout: report it as a finding)
        page.screenshot(path=str(shots / "search.png"))
        return [f"search for {SEARCH!r} found nothing"]
    try:  # Sphinx's searchtools writes its summary when the list is complete
        page.locator("#search-results .search-summary").wait_for(timeout=30_000)
    except Exception:  # noqa: BLE001 (Playwright's timeout: report it as a finding)
        return [f"search for {SEARCH!r} did not finish"]
    page.screenshot(path=str(shots / "search.png"))
    found = [results.nth(i).locator("a").first.inner_text() for i in range(results.count())]
    print(f"search {SEARCH!r}: {len(found)} pages, first: {found[:5]}", flush=True)
    return []


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-build", action="store_true", help="check build/docs as it is")
    parser.add_argument("--site", type=Path, default=ROOT / "build" / "docs")
    parser.add_argument("--out", type=Path, default=ROOT / "build" / "site-check")
    args = parser.parse_args(argv)
    missing = missing_browser()
    if missing:
        print(missing, file=sys.stderr)
        return 2
    if not args.no_build:
        print(f"built the site in {build(args.site):.0f} s", flush=True)
    if not (args.site / "index.html").exists():
        print(f"no site in {args.site}: build it first (drop --no-build)", file=sys.stderr)
        return 1
    shutil.rmtree(args.out, ignore_errors=True)
    args.out.mkdir(parents=True)
    from playwright.sync_api import sync_playwright

    server = serve(args.site)
    base = f"http://127.0.0.1:{server.server_address[1]}"
    problems = {}
    try:
        with sync_playwright() as playwright:
            browser = playwright.chromium.launch(executable_path=CHROMIUM, args=LAUNCH_ARGS)
            for name, path, _ in PAGES:
                problems[name] = check_page(browser, base, name, path, args.out)
            problems["search"] = check_search(browser, base, args.out)
            browser.close()
    finally:
        server.shutdown()
    failed = {name: found for name, found in problems.items() if found}
    for name, found in failed.items():
        for problem in found:
            print(f"FAIL {name}: {problem}", file=sys.stderr)
    print(f"screenshots in {args.out}", flush=True)
    print("all checks passed" if not failed else f"{len(failed)} page(s) with problems")
    return 1 if failed else 0


if __name__ == "__main__":
    raise SystemExit(main())
