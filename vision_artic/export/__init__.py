"""URDF export: a :class:`~vision_artic.core.model.KinematicModel` as URDF joints.

:mod:`vision_artic.export.urdf_model` turns the model's tree into URDF links and joints
(``urdf_model``), :mod:`vision_artic.export.approximate` chooses the joint of a link URDF
cannot express (an LLE/GP link), :mod:`vision_artic.export.planar` is the planar joint's
geometry; :mod:`vision_artic.io.urdf` writes the XML.
"""
