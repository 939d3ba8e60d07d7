"""Derived copies of a JSBSim model: the ``[[jsbsim.patch]]`` edits applied to a copy of its XML.

Owns :func:`derive_model`: the copy of the installed model's folder in the plant's output (working)
directory, named by a hash of everything it is made of and reused when it is intact, the edits
applied with ``xml.etree.ElementTree``, the record kept in :data:`DERIVED_MANIFEST`, and the
temporary folder renamed into place so a reader never sees a half-written copy.  It must never
write into the installed jsbsim package, nor load, trim or run a model; it imports
:mod:`flightmfsmc.plants.jsbsim_boundary` only of the ``jsbsim_*`` modules.
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

from ..errors import ScenarioError
from .jsbsim_boundary import import_jsbsim

__all__ = ["DERIVED_MANIFEST", "DERIVE_FORMAT", "derive_model"]

DERIVED_MANIFEST = "DERIVED.json"
DERIVE_FORMAT = 2   # part of a derived copy's hash: bump when derive_model writes copies differently


def derive_model(ac, work_dir):
    """Derive the patched copy of ``ac``'s model (``[[jsbsim.patch]]``) in ``work_dir``; return its record.

    The model's folder ``jsbsim.get_default_root_dir()/aircraft/<model>/`` is
    copied to ``work_dir/jsbsim-derived-<hash>/<model>/`` (its own files, e.g. a
    ``Systems/`` folder, keep working; engines and shared systems still come
    from the installed package, as JSBSim's engine and systems paths are left
    alone) and the edits are applied to ``<model>.xml`` with
    ``xml.etree.ElementTree`` (comments are dropped).  Point JSBSim at the copy
    with ``fdm.set_aircraft_path(record["aircraft_path"])`` before
    ``load_model``.  Nothing is written into the installed package.  The hash
    covers every file of the model folder, the edits, the jsbsim version and
    :data:`DERIVE_FORMAT`, so a later reset with the same directory reuses the
    copy (the record is kept in ``DERIVED.json`` beside the derived XML; its
    paths are those of where the copy is now, and a copy whose XML no longer
    has the recorded SHA-256 is derived again).

    Parameters
    ----------
    ac : dict
        Validated aircraft (:func:`load_aircraft`) with a non-empty ``patch`` list.
    work_dir : str or Path
        The plant's output (working) directory (made absolute: JSBSim resolves
        relative paths against its own root, inside the package).

    Returns
    -------
    dict
        ``model``, ``source`` (installed XML), ``source_sha256``, ``derived``
        (derived XML), ``derived_sha256``, ``aircraft_path`` (for ``set_aircraft_path``),
        ``patches`` (each edit with ``matched``, the number of elements it
        removed or 1 for an insert), ``jsbsim_version``.

    Raises
    ------
    ScenarioError
        The model has no XML in the package, or an edit matches no element
        (an upstream change of the model must not leave the augmentation on
        silently), or an insert matches more than one.
    """
    import hashlib
    import json
    import shutil
    import xml.etree.ElementTree as ET

    jsbsim = import_jsbsim()
    file, model = ac.get("path"), ac["model"]
    src_dir = Path(jsbsim.get_default_root_dir()) / "aircraft" / model
    src_xml = src_dir / f"{model}.xml"
    if not src_xml.is_file():
        raise ScenarioError(file, "jsbsim.model", f"a JSBSim model with an XML file {src_xml} to derive the "
                            "patched copy from ([[jsbsim.patch]])", model)
    source = src_xml.read_bytes()
    patches = [{k: pt[k] for k in ("op", "path", "xml", "doc")} for pt in ac["patch"]]
    version = getattr(jsbsim, "__version__", "")
    # the copy's name hashes everything it is made of: every file of the model folder, the edits, the
    # jsbsim version and this function's format; a cached copy whose XML no longer hashes as recorded
    # is made again
    h = hashlib.sha256(json.dumps({"format": DERIVE_FORMAT, "jsbsim": version, "patches": patches},
                                  sort_keys=True).encode())
    for f in sorted(q for q in src_dir.rglob("*") if q.is_file()):
        h.update(f.relative_to(src_dir).as_posix().encode() + b"\0" + f.read_bytes())
    digest = h.hexdigest()[:16]
    work_dir = Path(work_dir).resolve()   # JSBSim resolves relative paths against its own root
    final = work_dir / f"jsbsim-derived-{digest}"
    manifest = final / model / DERIVED_MANIFEST
    if manifest.is_file():   # derived by an earlier reset into the same directory (it may have moved since)
        record = json.loads(manifest.read_text())
        record.update(derived=str(final / model / src_xml.name), aircraft_path=str(final))
        xml_now = final / model / src_xml.name
        if xml_now.is_file() and hashlib.sha256(xml_now.read_bytes()).hexdigest() == record.get("derived_sha256"):
            return record
        shutil.rmtree(final, ignore_errors=True)   # edited or damaged since: derive it again

    root = ET.fromstring(source)
    name = src_xml.name
    done = []
    for i, pt in enumerate(patches):
        key = f"jsbsim.patch[{i}]"
        steps = pt["path"].split("/")
        if pt["op"] == "remove":
            parent_path = "/".join(steps[:-1]) or "."
            hits = [(par, el) for par in root.findall(parent_path) for el in par.findall(steps[-1])]
            for par, el in hits:
                par.remove(el)
        else:
            hits = [root] if pt["path"] == "." else root.findall(pt["path"])
            if len(hits) > 1:
                raise ScenarioError(file, f"{key}.path", f"a path matching exactly one element of {name} for an "
                                    f"insert (patch {key} matched {len(hits)}: add an [@name='...'] predicate)",
                                    pt["path"])
            if hits:
                hits[0].append(ET.fromstring(pt["xml"]))
        if not hits:
            raise ScenarioError(file, f"{key}.path", f"a path matching an element of {name}: patch {key} "
                                f"({pt['op']} {pt['path']!r}) matched no element in {name} (installed {src_xml}); "
                                "has the model changed upstream? Its edit would silently not happen", pt["path"])
        done.append({**pt, "matched": len(hits)})
    ET.register_namespace("xsi", "http://www.w3.org/2001/XMLSchema-instance")
    derived_xml = ET.tostring(root, encoding="utf-8", xml_declaration=True)
    record = {"model": model, "source": str(src_xml), "source_sha256": hashlib.sha256(source).hexdigest(),
              "derived": str(final / model / name), "derived_sha256": hashlib.sha256(derived_xml).hexdigest(),
              "aircraft_path": str(final), "patches": done, "jsbsim_version": version}
    # build beside the final folder and rename it into place: a reader never sees a half-written copy
    work_dir.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=".derive-", dir=work_dir))
    try:
        shutil.copytree(src_dir, tmp / model)
        (tmp / model / name).write_bytes(derived_xml)
        (tmp / model / DERIVED_MANIFEST).write_text(json.dumps(record, indent=2) + "\n")
        try:
            os.rename(tmp, final)
        except OSError:
            if not manifest.is_file():   # not a concurrent derivation of the same copy
                raise
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return record
