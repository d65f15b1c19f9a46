# SPDX-License-Identifier: GPL-3.0-or-later
"""The Blender part of the turntable (bpy): the image-based jewel as a Blender object and its .glb
(:mod:`.model`), the preview files the turntable command writes (:mod:`.preview`, a process of its
own) and Cycles ground-truth captures of the project's parametric jewels (:mod:`.render_capture`).
"""
