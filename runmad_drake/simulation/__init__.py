"""Forward simulation of the runMaD model: Drake ``LeafSystem`` wrappers of the force
elements on the ``MultibodyPlant`` (:mod:`runmad_drake.simulation.systems`)."""
