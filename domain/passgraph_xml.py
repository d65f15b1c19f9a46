# SPDX-License-Identifier: GPL-3.0-or-later
"""XML writer of the pass graph, in the spirit of the paper's Virtual Choreographer scene
language (paper, section 3.2: "the use of XML data encoding makes automatic scene generation
simple, and translates to other XML-based scene languages").

The document holds the same facts as the JSON (:func:`.passgraph.to_dict`), as elements:
``<resources>`` with one ``<texture>``/``<video>``/``<fbo>`` each, and ``<passes>`` in
topological order, each with ``<input>``, ``<draw node=...>``, a ``<shader>`` with typed
``<param>`` children and an ``<output>``. Deterministic: attributes in a fixed order, params by
sorted name, floats as built, LF line ends, no timestamps. Writer only; JSON is the format the
runtime and the Blender glue read back.
"""

from __future__ import annotations

from xml.sax.saxutils import escape, quoteattr

from .passgraph import FORMAT, PassGraph, validate

_ELEMENT = {
    "video": "video",
    "texture": "texture",
    "cubemap": "cubemap",
    "target": "fbo",
    "cubemap_target": "cubemap_fbo",
}


def _attrs(pairs) -> str:
    return "".join(f" {k}={quoteattr(_text(v))}" for k, v in pairs if v is not None and v != "")


def _text(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, (list, tuple)):
        return " ".join(_text(v) for v in value)
    return str(value)


def _param(name, value, indent: str, out: list[str]) -> None:
    if isinstance(value, dict):
        out.append(f'{indent}<param{_attrs([("name", name), ("type", "group")])}>')
        for key in sorted(value):
            _param(key, value[key], indent + " ", out)
        out.append(f"{indent}</param>")
    elif isinstance(value, list) and any(isinstance(v, (dict, list)) for v in value):
        out.append(f'{indent}<param{_attrs([("name", name), ("type", "list")])}>')
        for i, item in enumerate(value):
            _param(str(i), item, indent + " ", out)
        out.append(f"{indent}</param>")
    else:
        kind = (
            "null"
            if value is None
            else "bool"
            if isinstance(value, bool)
            else "int"
            if isinstance(value, int)
            else "float"
            if isinstance(value, float)
            else "vector"
            if isinstance(value, list)
            else "string"
        )
        shown = "" if value is None else _text(value)
        out.append(f'{indent}<param{_attrs([("name", name), ("type", kind)])}' f' value={quoteattr(shown)}/>')


def to_xml(graph: PassGraph, validated: bool = False) -> str:
    """The XML document of ``graph``, checked first (:func:`~.passgraph.validate`) unless the
    caller just did (``validated=True``)."""
    if not validated:
        validate(graph)
    out = [
        '<?xml version="1.0" encoding="UTF-8"?>',
        f"<passgraph{_attrs([('format', FORMAT), ('version', graph.version)])}"
        f"{_attrs([('screen', list(graph.screen))])}>",
    ]
    f = graph.frame
    out.append(
        f" <frame{_attrs([(k, f[k]) for k in sorted(f) if k != 'note'])}>" f"{escape(f.get('note', ''))}</frame>"
    )
    out.append(" <branches>")
    for b in graph.branches:
        out.append(f"  <branch{_attrs([('id', b.id), ('jewels', list(b.jewels))])}/>")
    out.append(" </branches>")
    out.append(" <nodes>")
    for n in graph.nodes:
        attrs = _attrs([("id", n.id), ("jewel", n.jewel), ("role", n.role), ("shading", n.shading)])
        out.append(f"  <node{attrs}/>")
    out.append(" </nodes>")
    out.append(" <resources>")
    for r in graph.resources:
        out.append(
            f"  <{_ELEMENT[r.kind]}"
            + _attrs(
                [
                    ("id", r.id),
                    ("format", r.format),
                    ("width", r.size[0]),
                    ("height", r.size[1]),
                    ("source", r.source),
                    ("uri", r.uri),
                    ("faces", list(r.faces) or None),
                    ("history", True if r.history else None),
                ]
            )
            + "/>"
        )
    out.append(" </resources>")
    out.append(" <passes>")
    for step, p in enumerate(graph.passes, 1):
        attrs = _attrs([("step", step), ("id", p.id), ("kind", p.kind), ("branch", p.branch)])
        out.append(f"  <pass{attrs}>")
        for i in p.inputs:
            frame = i.frame if i.frame != "current" else None
            out.append(f"   <input{_attrs([('resource', i.resource), ('role', i.role), ('frame', frame)])}/>")
        for node in p.draws:
            out.append(f"   <draw{_attrs([('node', node)])}/>")
        out.append(f"   <shader{_attrs([('name', p.shader)])}>")
        for key in sorted(p.params):
            _param(key, p.params[key], "    ", out)
        out.append("   </shader>")
        out.append(f"   <output{_attrs([('target', p.output), ('depth', p.depth)])}/>")
        out.append("  </pass>")
    out.append(" </passes>")
    out.append(" <log>")
    for e in graph.log:
        out.append(
            f"  <decision{_attrs([('rule', e.rule), ('subjects', ' '.join(e.subjects) or None)])}>"
            f"{escape(e.detail)}</decision>"
        )
    out.append(" </log>")
    out.append("</passgraph>")
    return "\n".join(out) + "\n"
