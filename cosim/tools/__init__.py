"""Host tools on top of everything: the animation, the bench and the tables measured or made from the models.

:mod:`~cosim.tools.animate` a recorded run as a GIF, :mod:`~cosim.tools.bench` speed and memory against the
models and other engines, :mod:`~cosim.tools.robot_table` the controller's gait table measured on the plant,
:mod:`~cosim.tools.doc_tables` the docs' interface and parameter tables from the models.
"""
