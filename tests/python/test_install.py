"""`pip install ./clients/python` into a fresh virtual environment with no
package index (--no-index): the in-tree build backend needs nothing from
the network, and the installed package is the tree's."""

import os
import subprocess
import sys
import tempfile
import unittest

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
PACKAGE = os.path.join(ROOT, "clients", "python")


class InstallTest(unittest.TestCase):
    def test_offline_install_into_a_venv(self):
        with tempfile.TemporaryDirectory(prefix="efeplan-venv-") as d:
            venv = os.path.join(d, "venv")
            subprocess.run([sys.executable, "-m", "venv", venv], check=True, timeout=300)
            py = os.path.join(venv, "bin", "python")
            env = {k: v for k, v in os.environ.items() if not k.startswith(("PIP_", "PYTHON"))}
            env["PIP_NO_INDEX"] = "1"
            env["PIP_DISABLE_PIP_VERSION_CHECK"] = "1"
            out = subprocess.run([py, "-m", "pip", "install", "--no-index", PACKAGE], env=env,
                                 capture_output=True, text=True, timeout=300)
            self.assertEqual(out.returncode, 0, out.stdout + out.stderr)
            check = subprocess.run(
                [py, "-c", "import efeplan, importlib.metadata as m; "
                           "print(efeplan.__version__, m.version('efeplan'), efeplan.__file__)"],
                env=env, cwd=d, capture_output=True, text=True, timeout=60)
            self.assertEqual(check.returncode, 0, check.stderr)
            version, meta_version, where = check.stdout.split()
            self.assertEqual(version, meta_version)
            self.assertTrue(where.startswith(venv), where)
            # The installed files are the tree's.
            for name in ("__init__.py", "client.py", "errors.py", "arrays.py"):
                with open(os.path.join(os.path.dirname(where), name), "rb") as a, \
                        open(os.path.join(PACKAGE, "efeplan", name), "rb") as b:
                    self.assertEqual(a.read(), b.read(), name)
            # And it uninstalls cleanly (RECORD lists every file).
            out = subprocess.run([py, "-m", "pip", "uninstall", "-y", "efeplan"], env=env,
                                 capture_output=True, text=True, timeout=120)
            self.assertEqual(out.returncode, 0, out.stderr)
            self.assertFalse(os.path.exists(os.path.dirname(where)))


if __name__ == "__main__":
    unittest.main()
