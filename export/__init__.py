# SPDX-License-Identifier: GPL-3.0-or-later
"""Export of jewels for the runtime mirror: glTF through Blender's own exporter with our user
extension hooks (:mod:`.hooks`), the pass graph (JSON + XML) and the product report, one jewel
(:mod:`.gltf`), a designer's own objects with materials (:mod:`.selection`), or many in
parallel worker processes (:mod:`.batch`, ``python -m jewel_mirror export``). Importing this
package imports neither ``bpy`` nor the exporter."""
