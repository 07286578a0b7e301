"""How fast is jaxslip against a plain numba loop, per vector width, and where does a step's time go?"""
