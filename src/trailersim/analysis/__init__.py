"""What a run did, measured: error indices and further metrics (:mod:`.metrics`), the sampling
rule of the swept path (:mod:`.sampling`), the swept path (:mod:`.swept`) and the clearance from a
site (:mod:`.clearance`). Import the modules; the package itself loads nothing (shapely loads with
:mod:`.swept` and :mod:`.clearance`)."""
