"""Run every example of README.md and docs/*.md against a live server and check (or rewrite)
the output shown under it.

An example is a ```sh block (a curl command, possibly with numpy's .npy made and read by
.venv/bin/python around it), directly followed by a ```json block with its output, the pair
preceded by an `<!-- example: NAME -->` line; names are unique across the files. The commands
address http://127.0.0.1:8000; here they are sent to a server started on a free port, run by
bash from the repository's root with the caller's PATH, as a reader would paste them.

    .venv/bin/python scripts/readme_examples.py          # check: exit 1 on any difference
    .venv/bin/python scripts/readme_examples.py --write  # rewrite the outputs in the files

Numbers are compared to rounding (``same_output``), and --write leaves an output that is the
same to rounding as it is.
"""

from __future__ import annotations

import argparse
import os
import re
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"


def documents() -> list[Path]:
    """The files whose examples are run: README.md, then docs/*.md in name order."""
    return [README, *sorted((ROOT / "docs").glob("*.md"))]
ADDRESS = "http://127.0.0.1:8000"
EXAMPLE = re.compile(
    r"<!-- example: (?P<name>[\w./-]+) -->\n```sh\n(?P<command>.*?)\n```\n"
    r"```json\n(?P<output>.*?)```\n", re.S)


@dataclass(frozen=True)
class Example:
    name: str
    command: str
    output: str
    span: tuple[int, int]


def examples(text: str) -> list[Example]:
    return [Example(m["name"], m["command"], m["output"], m.span("output"))
            for m in EXAMPLE.finditer(text)]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port: int = s.getsockname()[1]
        return port


class Server:
    """`python -m app` on a free loopback port, with default settings."""

    def __init__(self) -> None:
        self.port = free_port()
        env = {k: v for k, v in os.environ.items() if not k.startswith("TRIFOCAL_")}
        env.update(TRIFOCAL_HOST="127.0.0.1", TRIFOCAL_PORT=str(self.port),
                   TRIFOCAL_LOG_LEVEL="warning")
        self.process = subprocess.Popen([sys.executable, "-m", "app"], cwd=ROOT, env=env)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            try:
                socket.create_connection(("127.0.0.1", self.port), timeout=0.5).close()
                return
            except OSError:
                time.sleep(0.1)
        self.stop()
        raise RuntimeError("the server did not start within 30 s")

    @property
    def address(self) -> str:
        return f"http://127.0.0.1:{self.port}"

    def stop(self) -> None:
        self.process.terminate()
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()


# A JSON number, or a Python float as numpy prints it
NUMBER = re.compile(r"-?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?")
# Numbers within this of each other (relative to the larger, or absolutely below 1) are the
# same: another CPU or BLAS rounds the optimiser's last bits differently (a distance of
# 1.97e-16 on one host, 1.67e-16 on another; the nearest tensor's entries to 1e-15).
ROUNDING = 1e-12


def same_output(got: str, shown: str) -> bool:
    """The same text between the numbers, and the numbers equal to ROUNDING."""
    if NUMBER.split(got) != NUMBER.split(shown):
        return False
    a, b = NUMBER.findall(got), NUMBER.findall(shown)
    return all(abs(float(x) - float(y)) <= ROUNDING * max(1.0, abs(float(x)), abs(float(y)))
               for x, y in zip(a, b, strict=True))     # as many: the texts between agree


def run(example: Example, address: str) -> tuple[int, str]:
    command = example.command.replace(ADDRESS, address)
    # The caller's PATH, unchanged: an example that needs numpy must say which interpreter
    # has it (.venv/bin/python), as a reader's shell would not find it in the system python3.
    done = subprocess.run(["bash", "-o", "pipefail", "-c", command], capture_output=True,
                          text=True, timeout=60, cwd=ROOT)
    return done.returncode, done.stdout


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--write", action="store_true", help="rewrite the outputs in the files")
    args = ap.parse_args()
    server = Server()
    failures, count = [], 0
    try:
        for path in documents():
            text = path.read_text()
            found = examples(text)
            count += len(found)
            pieces, last = [], 0
            for ex in found:
                code, out = run(ex, server.address)
                where = f"{path.relative_to(ROOT)}: {ex.name}"
                if code != 0:
                    failures.append(f"{where}: the command failed with exit code {code}")
                elif not same_output(out, ex.output):
                    failures.append(f"{where}: the output differs from the one shown")
                new = args.write and code == 0 and not same_output(out, ex.output)
                pieces += [text[last:ex.span[0]], out if new else ex.output]
                last = ex.span[1]
            if args.write:
                path.write_text("".join(pieces) + text[last:])
    finally:
        server.stop()
    if args.write:
        print(f"rewrote the outputs of {count} examples")
        return 0
    for f in failures:
        print(f)
    print(f"{count} examples, {len(failures)} differ"
          + ("; run scripts/readme_examples.py --write after checking them" if failures else ""))
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
