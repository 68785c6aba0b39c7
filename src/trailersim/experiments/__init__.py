"""Experiments built on the simulator and the batch engines: the paper's (:mod:`.paper`), the
robustness grid (:mod:`.robustness`), controllers side by side (:mod:`.comparison`) and the aisle
scenarios (:mod:`.aisles`)."""
