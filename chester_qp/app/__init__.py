"""The application built on chester_qp's core: scenario files and their runs
(:mod:`.scenario`, :mod:`.rollout`), what a run is measured and summed up by
(:mod:`.clearance`, :mod:`.summary`), its figures and videos (:mod:`.plots`,
:mod:`.render`) and the ``chester-qp`` command line (:mod:`.cli`)."""
