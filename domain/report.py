# SPDX-License-Identifier: GPL-3.0-or-later
"""The product report: stones, cut, size, carat, quantity, metal, grams and warnings.

One plain dictionary (:func:`product_report`) is the report; JSON, CSV, HTML and the terminal
table are views of it.
"""

from __future__ import annotations

import base64
import csv
import html
import io
import json
from pathlib import Path

from .config import write_atomic

REPORT_FORMAT = "jewel_mirror.report"
REPORT_VERSION = 1


def product_report(jewel, weights) -> dict:
    """The report of a built jewel and its :class:`~.weights.Weights`."""
    from . import catalogue

    cfg = jewel.config
    stones = [
        {
            "part": g.part,
            "cut": g.cut,
            "gem": g.gem,
            "gem_name": catalogue.stone(g.gem).name,
            "width_mm": round(g.width_mm, 3),
            "length_mm": round(g.length_mm, 3),
            "depth_mm": round(g.depth_mm, 3),
            "quantity": g.quantity,
            "carat_each": round(g.carat_each, 4),
            "carat_total": round(g.carat_total, 4),
            "setting": g.setting,
        }
        for g in weights.stones
    ]
    metals = [
        {
            "metal": m.metal,
            "name": m.name,
            "density_g_cm3": m.density,
            "volume_mm3": round(m.volume_mm3, 3),
            "grams": round(m.grams, 3),
            "parts": m.parts,
            "summed_part_volume_mm3": round(m.summed_volume_mm3, 3),
        }
        for m in weights.metals
    ]
    return {
        "format": REPORT_FORMAT,
        "version": REPORT_VERSION,
        "jewel": cfg.name,
        "description": cfg.description,
        "stones": stones,
        "metals": metals,
        "rings": ring_sizes(cfg),
        "totals": {
            "stones": sum(s["quantity"] for s in stones),
            "carat": round(sum(g.carat_total for g in weights.stones), 4),
            "metal_grams": round(sum(m.grams for m in weights.metals), 3),
        },
        "warnings": [{"kind": w.kind, "parts": w.parts, "message": w.message} for w in weights.warnings],
    }


def ring_sizes(cfg) -> list[dict]:
    """Each shank's inner diameter and circumference, and its size in every system (the
    nearest standard size; null where the system's chart does not reach)."""
    import math

    from . import ringsize
    from .errors import JewelError

    out = []
    for p in cfg.parts:
        if p.kind != "shank":
            continue
        circumference = math.pi * p.params["inner_diameter"]
        sizes = {}
        for system in ringsize.SYSTEMS:
            try:
                sizes[system] = ringsize.to_system(system, circumference)
            except JewelError:
                sizes[system] = None
        out.append(
            {
                "part": p.id,
                "inner_diameter_mm": round(p.params["inner_diameter"], 3),
                "circumference_mm": round(circumference, 3),
                "sizes": sizes,
            }
        )
    return out


def size_text(stone: dict) -> str:
    """A stone row's size as jewellers write it: the diameter, or length x width (mm)."""
    if stone["width_mm"] == stone["length_mm"]:
        return f"{stone['width_mm']:.2f}"
    return f"{stone['length_mm']:.2f}x{stone['width_mm']:.2f}"


def to_json(report: dict) -> str:
    return json.dumps(report, indent=2, sort_keys=True) + "\n"


CSV_COLUMNS = ("item", "part", "description", "material", "size_mm", "quantity", "carat_each", "carat_total", "grams")


def to_csv(report: dict) -> str:
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    for s in report["stones"]:
        size = size_text(s)
        writer.writerow(
            (
                "stone",
                s["part"],
                s["cut"],
                s["gem"],
                size,
                s["quantity"],
                f"{s['carat_each']:.4f}",
                f"{s['carat_total']:.4f}",
                "",
            )
        )
    for m in report["metals"]:
        writer.writerow(("metal", ";".join(m["parts"]), m["name"], m["metal"], "", 1, "", "", f"{m['grams']:.3f}"))
    for r in report.get("rings", []):
        writer.writerow(("ring", r["part"], "inner diameter", "", f"{r['inner_diameter_mm']:.2f}", 1, "", "", ""))
    for w in report["warnings"]:
        writer.writerow(("warning", ";".join(w["parts"]), w["message"], "", "", "", "", "", ""))
    return out.getvalue()


def to_text(report: dict) -> str:
    """The report as a terminal table."""
    lines = [f"Jewel {report['jewel']}"]
    width = max([14] + [len(s["part"]) + 2 for s in report["stones"]])
    lines.append(f"  {'stone':<{width}}{'cut':<10}{'gem':<16}{'size mm':>12}{'qty':>6}{'ct each':>10}{'ct':>10}")
    for s in report["stones"]:
        size = size_text(s)
        lines.append(
            f"  {s['part']:<{width}}{s['cut']:<10}{s['gem']:<16}{size:>12}{s['quantity']:>6}"
            f"{s['carat_each']:>10.3f}{s['carat_total']:>10.3f}"
        )
    for m in report["metals"]:
        lines.append(f"  metal {m['name']:<40} {m['volume_mm3']:>10.1f} mm3 {m['grams']:>9.3f} g")
    for r in report.get("rings", []):
        sizes = ", ".join(
            f"{k.upper() if len(k) <= 3 else k.title()} {v}" for k, v in r["sizes"].items() if v is not None
        )
        lines.append(f"  ring {r['part']}: inner diameter {r['inner_diameter_mm']:.2f} mm ({sizes})")
    t = report["totals"]
    lines.append(f"  total: {t['stones']} stones, {t['carat']:.3f} ct, {t['metal_grams']:.3f} g metal")
    for w in report["warnings"]:
        lines.append(f"  warning: {w['message']}")
    return "\n".join(lines) + "\n"


def to_html(report: dict, picture_png: bytes | None = None) -> str:
    """A self-contained HTML page (the picture embedded as a data URI)."""
    e = html.escape
    rows = "".join(
        f"<tr><td>{e(s['part'])}</td><td>{e(s['cut'])}</td><td>{e(s['gem_name'])}</td>"
        f"<td>{s['width_mm']:.2f} x {s['length_mm']:.2f} x {s['depth_mm']:.2f}</td>"
        f"<td>{s['quantity']}</td><td>{s['carat_each']:.3f}</td><td>{s['carat_total']:.3f}</td></tr>"
        for s in report["stones"]
    )
    metal_rows = "".join(
        f"<tr><td>{e(m['name'])}</td><td>{e(', '.join(m['parts']))}</td>"
        f"<td>{m['volume_mm3']:.1f}</td><td>{m['grams']:.3f}</td></tr>"
        for m in report["metals"]
    )
    warnings = "".join(f"<li>{e(w['message'])}</li>" for w in report["warnings"]) or "<li>none</li>"
    rings = "".join(
        f"<tr><td>{e(r['part'])}</td><td>{r['inner_diameter_mm']:.2f}</td><td>{r['circumference_mm']:.2f}</td>"
        + "".join(f"<td>{e(str(v)) if v is not None else '-'}</td>" for v in r["sizes"].values())
        + "</tr>"
        for r in report.get("rings", [])
    )
    ring_head = "".join(f"<th>{e(k)}</th>" for k in (report["rings"][0]["sizes"] if report.get("rings") else {}))
    ring_table = (
        (
            f"<h2>Ring size</h2><table><tr><th>part</th><th>inner diameter mm</th>"
            f"<th>circumference mm</th>{ring_head}</tr>{rings}</table>"
        )
        if rings
        else ""
    )
    picture = ""
    if picture_png:
        data = base64.b64encode(picture_png).decode("ascii")
        picture = f'<img alt="render of {e(report["jewel"])}" src="data:image/png;base64,{data}">'
    t = report["totals"]
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{e(report['jewel'])} - product report</title>
<style>body{{font-family:sans-serif;margin:2em}}table{{border-collapse:collapse}}
td,th{{border:1px solid #999;padding:.3em .6em;text-align:left}}img{{max-width:480px}}</style>
</head><body>
<h1>{e(report['jewel'])}</h1><p>{e(report.get('description', ''))}</p>
{picture}
<h2>Stones</h2><table><tr><th>part</th><th>cut</th><th>gem</th><th>width x length x depth mm</th>
<th>quantity</th><th>ct each</th><th>ct total</th></tr>{rows}</table>
<h2>Metal</h2><table><tr><th>metal</th><th>parts</th><th>volume mm&sup3;</th><th>grams</th></tr>
{metal_rows}</table>
{ring_table}
<h2>Totals</h2><p>{t['stones']} stones, {t['carat']:.3f} ct; {t['metal_grams']:.3f} g of metal</p>
<h2>Warnings</h2><ul>{warnings}</ul>
</body></html>
"""


def write_all(report: dict, directory: str | Path, picture_png: bytes | None = None) -> list[Path]:
    """Write NAME.report.json, NAME.report.csv and NAME.report.html (each atomically)."""
    directory = Path(directory)
    name = report["jewel"]
    paths = [directory / f"{name}.report.json", directory / f"{name}.report.csv", directory / f"{name}.report.html"]
    for path, text in zip(paths, (to_json(report), to_csv(report), to_html(report, picture_png))):
        write_atomic(path, text)
    if picture_png:
        png = directory / f"{name}.png"
        write_atomic(png, picture_png)
        paths.append(png)
    return paths
