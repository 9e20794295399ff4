# openapi-python-client's default post-hooks run whatever ruff is on PATH over the generated
# code; ruff 0.17's fixes (e.g. `*args: Any` -> `*args: object` in client.py) break mypy --strict.
# Without hooks the package is exactly what the generator wrote, and it type-checks.
post_hooks: []
