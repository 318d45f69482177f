"""The README's "paper's experiment in ten lines" (clients/python/README.md),
run as written against the real server: it prints the numbers of the main
README's "Reproducing the paper" table."""

import os
import re
import subprocess
import sys
import unittest

from server_process import start_for_module

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
SERVER = None


def setUpModule():
    global SERVER
    SERVER = start_for_module()


def readme_block(path, heading):
    with open(path, encoding="utf-8") as f:
        text = f.read()
    section = text.split(heading, 1)[1]
    return re.search(r"```python\n(.*?)```", section, re.S).group(1)


class ReadmeTest(unittest.TestCase):
    def test_the_ten_lines(self):
        code = readme_block(os.path.join(ROOT, "clients", "python", "README.md"),
                            "## The paper's experiment in ten lines")
        lines = [line for line in code.splitlines() if line.strip()]
        self.assertLessEqual(len(lines), 10, code)
        env = dict(os.environ, EFEPLAN_URL=SERVER.url,
                   PYTHONPATH=os.path.join(ROOT, "clients", "python"))
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, timeout=600)
        self.assertEqual(out.returncode, 0, out.stderr)
        printed = {}
        for m in re.finditer(r"^(\w+): final distance ([\d.]+), closest to the station ([\d.]+), "
                             r"lost (\d+)%$", out.stdout, re.M):
            printed[m.group(1)] = (m.group(2), m.group(3), m.group(4))
        self.assertEqual(set(printed), {"EFE1", "EFE2", "EFER"}, out.stdout)
        self.assertRegex(out.stdout, r"\w+ done 300/300")  # print_progress's last line

        # The main README's table: | agent | final +- se | min +- se | error | lost |
        with open(os.path.join(ROOT, "README.md"), encoding="utf-8") as f:
            main = f.read().split("## Reproducing the paper", 1)[1]
        table = {}
        for m in re.finditer(r"^\| (EFE\w) \| ([\d.]+) \+- [\d.]+ \| ([\d.]+) \+- [\d.]+ \| "
                             r"[\d.]+ \+- [\d.]+ \| (\d+)% \|$", main, re.M):
            table.setdefault(m.group(1), (m.group(2), m.group(3), m.group(4)))
        self.assertEqual(printed, table)


if __name__ == "__main__":
    unittest.main()
