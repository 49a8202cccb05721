"""clients/python/examples/drive_race.py drives a race to the finish against the real daemon."""
from __future__ import annotations

import os
import re
import subprocess
import sys
import unittest

from harness import REPO, DaemonTestCase

EXAMPLE = os.path.join(REPO, "clients", "python", "examples", "drive_race.py")


class ExampleTest(DaemonTestCase):

    def run_example(self, *args: str) -> str:
        out = subprocess.run([sys.executable, EXAMPLE, "--url", self.daemon.url, *args],
                             capture_output=True, text=True, timeout=600)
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
