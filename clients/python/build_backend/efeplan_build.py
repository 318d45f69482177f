"""A PEP 517 / PEP 660 build backend for the efeplan client, standard library only.

pip builds a package in an isolated environment and, with the usual
backends, first downloads setuptools or another backend from a package
index. This backend needs nothing but Python itself, so
``pip install ./clients/python`` works on a machine without network access.

It reads the ``[project]`` table of pyproject.toml (name, version,
description, readme, requires-python, dependencies, optional-dependencies)
and ``[tool.efeplan-build] packages``, and writes:

- a wheel (``build_wheel``): the packages' ``.py`` files and a
  ``<name>-<version>.dist-info`` folder (METADATA, WHEEL, RECORD);
- an editable wheel (``build_editable``): a ``.pth`` file that puts this
  folder on ``sys.path``;
- a source distribution (``build_sdist``).
"""

import base64
import hashlib
import io
import os
import tarfile
import tomllib
import zipfile

_HERE = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
_TAG = "py3-none-any"


def _project():
    with open(os.path.join(_HERE, "pyproject.toml"), "rb") as f:
        doc = tomllib.load(f)
    project = doc["project"]
    packages = doc.get("tool", {}).get("efeplan-build", {}).get("packages", [])
    return project, packages


def _dist_name(project):
    return project["name"].replace("-", "_")


def _metadata(project):
    lines = [
        "Metadata-Version: 2.1",
        "Name: " + project["name"],
        "Version: " + project["version"],
    ]
    if "description" in project:
        lines.append("Summary: " + project["description"])
    if "requires-python" in project:
        lines.append("Requires-Python: " + project["requires-python"])
    for dep in project.get("dependencies", []):
        lines.append("Requires-Dist: " + dep)
    for extra, deps in project.get("optional-dependencies", {}).items():
        lines.append("Provides-Extra: " + extra)
        for dep in deps:
            lines.append('Requires-Dist: %s; extra == "%s"' % (dep, extra))
    body = ""
    readme = project.get("readme")
    if readme:
        lines.append("Description-Content-Type: text/markdown")
        with open(os.path.join(_HERE, readme), encoding="utf-8") as f:
            body = f.read()
    return "\n".join(lines) + "\n\n" + body


def _wheel_file():
    return "Wheel-Version: 1.0\nGenerator: efeplan_build\nRoot-Is-Purelib: true\nTag: %s\n" % _TAG


def _package_files(packages):
    """(archive name, absolute path) of every .py file of the packages, sorted."""
    out = []
    for package in packages:
        root = os.path.join(_HERE, package)
        for folder, dirs, files in os.walk(root):
            dirs[:] = sorted(d for d in dirs if d != "__pycache__")
            for name in sorted(files):
                if name.endswith(".py") or name == "py.typed":
                    path = os.path.join(folder, name)
                    out.append((os.path.relpath(path, _HERE).replace(os.sep, "/"), path))
    return out


def _record_hash(data):
    digest = base64.urlsafe_b64encode(hashlib.sha256(data).digest()).rstrip(b"=")
    return "sha256=" + digest.decode("ascii")


def _write_wheel(wheel_directory, entries):
    """entries: (archive name, bytes); adds the dist-info files and RECORD."""
    project, _ = _project()
    dist = _dist_name(project)
    info = "%s-%s.dist-info" % (dist, project["version"])
    entries = list(entries) + [
        (info + "/METADATA", _metadata(project).encode("utf-8")),
        (info + "/WHEEL", _wheel_file().encode("utf-8")),
    ]
    record = "".join("%s,%s,%d\n" % (name, _record_hash(data), len(data)) for name, data in entries)
    record += info + "/RECORD,,\n"
    entries.append((info + "/RECORD", record.encode("utf-8")))
    filename = "%s-%s-%s.whl" % (dist, project["version"], _TAG)
    with zipfile.ZipFile(os.path.join(wheel_directory, filename), "w", zipfile.ZIP_DEFLATED) as z:
        for name, data in entries:
            # A fixed date: the same tree gives the same wheel.
            zinfo = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
            zinfo.external_attr = 0o644 << 16
            zinfo.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(zinfo, data)
    return filename


# ------------------------------------------------------------------ PEP 517

def get_requires_for_build_wheel(config_settings=None):
    return []


def get_requires_for_build_sdist(config_settings=None):
    return []


def get_requires_for_build_editable(config_settings=None):
    return []


def prepare_metadata_for_build_wheel(metadata_directory, config_settings=None):
    project, _ = _project()
    info = "%s-%s.dist-info" % (_dist_name(project), project["version"])
    os.makedirs(os.path.join(metadata_directory, info), exist_ok=True)
    with open(os.path.join(metadata_directory, info, "METADATA"), "w", encoding="utf-8") as f:
        f.write(_metadata(project))
    with open(os.path.join(metadata_directory, info, "WHEEL"), "w", encoding="utf-8") as f:
        f.write(_wheel_file())
    return info


prepare_metadata_for_build_editable = prepare_metadata_for_build_wheel


def build_wheel(wheel_directory, config_settings=None, metadata_directory=None):
    _, packages = _project()
    entries = []
    for name, path in _package_files(packages):
        with open(path, "rb") as f:
            entries.append((name, f.read()))
    return _write_wheel(wheel_directory, entries)


def build_editable(wheel_directory, config_settings=None, metadata_directory=None):
    project, _ = _project()
    pth = (_HERE + "\n").encode("utf-8")
    return _write_wheel(wheel_directory, [("%s.pth" % _dist_name(project), pth)])


def build_sdist(sdist_directory, config_settings=None):
    project, packages = _project()
    base = "%s-%s" % (_dist_name(project), project["version"])
    filename = base + ".tar.gz"
    files = [("pyproject.toml", os.path.join(_HERE, "pyproject.toml")),
             ("build_backend/efeplan_build.py", os.path.abspath(__file__))]
    if project.get("readme"):
        files.append((project["readme"], os.path.join(_HERE, project["readme"])))
    files += _package_files(packages)
    with tarfile.open(os.path.join(sdist_directory, filename), "w:gz", format=tarfile.PAX_FORMAT) as t:
        pkg_info = _metadata(project).encode("utf-8")
        ti = tarfile.TarInfo(base + "/PKG-INFO")
        ti.size = len(pkg_info)
        ti.mode = 0o644
        t.addfile(ti, io.BytesIO(pkg_info))
        for name, path in files:
            t.add(path, arcname=base + "/" + name, recursive=False)
    return filename
