"""Many solves at once on a Dask cluster: random starts side by side (:mod:`.starts`) and
studies of many problems from one spec file, resumable and fault tolerant (:mod:`.sweep`,
``runmad sweep``); where they run: :mod:`.cluster` (a local cluster, an existing
scheduler, or batch jobs through ``dask-jobqueue``)."""
