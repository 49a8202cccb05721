"""clients/python/examples/drive_race.py drives a race to the finish against the real daemon, with
the installed client package (run.sh installs clients/python into its venv)."""
from __future__ import annotations

import importlib.metadata
import os
import re
import subprocess
import sys
import tempfile
import unittest

import rapid_client
from harness import REPO, DaemonTestCase

EXAMPLE = os.path.join(REPO, "clients", "python", "examples", "drive_race.py")


class InstalledPackageTest(unittest.TestCase):
    """The tests run the installed package, not clients/python's sources."""

    def test_imported_from_site_packages(self) -> None:
        where = os.path.realpath(rapid_client.__file__)
        sources = os.path.realpath(os.path.join(REPO, "clients", "python"))
        self.assertFalse(where.startswith(sources + os.sep), where)
        self.assertTrue(where.startswith(os.path.realpath(sys.prefix) + os.sep), (where, sys.prefix))
        self.assertTrue(os.path.isfile(os.path.join(os.path.dirname(where), "py.typed")))
        self.assertEqual(importlib.metadata.version("rapid-client"), rapid_client.__version__)

    def test_imports_outside_the_source_tree(self) -> None:
        out = subprocess.run([sys.executable, "-c", "import rapid_client; print(rapid_client.__file__)"],
                             capture_output=True, text=True, timeout=60, cwd=tempfile.gettempdir())
        self.assertEqual(out.returncode, 0, out.stderr)
        self.assertEqual(os.path.realpath(out.stdout.strip()), os.path.realpath(rapid_client.__file__))


class ExampleTest(DaemonTestCase):

    def run_example(self, *args: str) -> str:
        out = subprocess.run([sys.executable, EXAMPLE, "--url", self.daemon.url, *args],
                             capture_output=True, text=True, timeout=600,
                             cwd=tempfile.gettempdir())
        self.assertEqual(out.returncode, 0, out.stdout[-2000:] + out.stderr[-2000:])
        return out.stdout

    def test_drive_race_hairpin_to_the_finish(self):
        text = self.run_example("--track", "hairpin", "--steps", "400")
        self.assertRegex(text, r"(?m)^winner: a[01] \(\d+\.\d+ s\)")
        self.assertEqual(len(re.findall(r"(?m)^step ", text)) > 100, True)
        self.assertRegex(text, r"a0 finished at t = ")
        self.assertRegex(text, r"a1 finished at t = ")

    def test_step_limit(self):
        text = self.run_example("--track", "oval", "--steps", "5")
        self.assertIn("no winner after 5 steps", text)
        self.assertEqual(len(re.findall(r"(?m)^step ", text)), 5)


if __name__ == "__main__":
    unittest.main()
