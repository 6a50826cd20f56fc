"""Experiment files written by the tools from one of experiments/: the same scene, cluster and
settings with another sweep, so that a tool's configurations run as one sweep (the bricks built
once per scene, the jobs in parallel) rather than one run each."""
from __future__ import annotations

import os
from pathlib import Path
from xml.etree import ElementTree

# Elements whose file attribute is a path relative to the experiment file's folder.
FILE_ATTRIBUTES = (("cluster", "platform"), ("dataset", "file"), ("cost_model", "file"))


def with_sweep(xml: Path, params: list[tuple[str, list[str]]], path: Path) -> Path:
    """Writes to `path` the experiment `xml` with its <sweep> replaced by `params` (key and its
    values, in sweep order) and its relative file names made absolute (the copy lives
    elsewhere). The copy is kept beside the tool's runs: it is their exact input."""
    return _with_params(xml, params, path, keep=False)


def with_sweep_added(xml: Path, params: list[tuple[str, list[str]]], path: Path) -> Path:
    """As with_sweep, but keeps the experiment's own sweep (its params with their labels, in
    their order) and appends `params` to it."""
    return _with_params(xml, params, path, keep=True)


def _with_params(xml: Path, params: list[tuple[str, list[str]]], path: Path, keep: bool) -> Path:
    tree = ElementTree.parse(xml)
    root = tree.getroot()
    sweep = root.find("sweep")
    if sweep is None:
        sweep = ElementTree.SubElement(root, "sweep")
    if not keep:
        for p in list(sweep):
            sweep.remove(p)
    for key, values in params:
        ElementTree.SubElement(sweep, "param", {"name": key, "values": " ".join(values)})
    _absolute_files(root, xml)
    return _write(tree, path)


def _absolute_files(root: ElementTree.Element, xml: Path) -> None:
    """Makes the file attributes of `root`'s elements (FILE_ATTRIBUTES) absolute, taken from
    `xml`'s folder as the experiment takes them: the copy lives elsewhere."""
    for element, attribute in FILE_ATTRIBUTES:
        found = root.find(element)
        if found is not None and found.get(attribute):
            found.set(attribute, os.fspath((xml.parent / found.get(attribute)).resolve()))


def _write(tree: ElementTree.ElementTree, path: Path) -> Path:
    """Writes `tree` to `path` whole or not at all (a temporary file renamed into place)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    tree.write(tmp, encoding="unicode", xml_declaration=True)
    os.replace(tmp, path)
    return path


# The experiment elements a <scene> file holds (kernel/scene/scene.h).
SCENE_ELEMENTS = ("dataset", "transfer_function", "camera", "image", "render", "shading")


def as_scene(xml: Path, sets: list[str], path: Path) -> Path:
    """Writes to `path` the scene of the experiment `xml` (its dataset, transfer function,
    camera, image, render and shading elements; relative file names made absolute) with the
    `--set`-style overrides `sets` ("element@attribute=value") of those elements applied, and
    `transfer_function=NAME` picking an entry of <transfer_functions>: the
    same scene the experiment's runs render, for render() or render_reference()."""
    root = ElementTree.parse(xml).getroot()
    scene = ElementTree.Element("scene", {"name": root.get("name", "scene")})
    for name in SCENE_ELEMENTS:
        found = root.find(name)
        if found is None and name == "transfer_function":
            found = _named_transfer_function(xml, root, sets)
        if found is not None:
            scene.append(found)
    _absolute_files(scene, xml)
    for item in sets:
        key, _, value = item.partition("=")
        element, _, attribute = key.partition("@")
        if element not in SCENE_ELEMENTS or not attribute:
            continue  # a cluster, compositing or occlusion setting: not the scene's
        found = scene.find(element)
        if found is None:
            found = ElementTree.SubElement(scene, element)
        found.set(attribute, value)
    return _write(ElementTree.ElementTree(scene), path)


def _named_transfer_function(xml: Path, root: ElementTree.Element,
                             sets: list[str]) -> ElementTree.Element | None:
    """The <transfer_functions> entry that the override `transfer_function=NAME` picks (the
    first entry without one, as the experiment's runs do), without its name: a scene has one
    transfer function and no name for it."""
    entries = root.findall("transfer_functions/transfer_function")
    if not entries:
        return None
    names = [value for key, _, value in (item.partition("=") for item in sets)
             if key == "transfer_function"]
    chosen = (next((e for e in entries if e.get("name") == names[-1]), None) if names
              else entries[0])
    if chosen is None:
        raise ValueError(f"{xml}: no transfer function named {names[-1]!r} in "
                         f"<transfer_functions> (known: "
                         f"{', '.join(e.get('name', '?') for e in entries)})")
    chosen.attrib.pop("name", None)
    return chosen
