"""Files, below every kind of content: HDF5 helpers and file kinds (:mod:`.hdf5`), audited
reads of untrusted files (:mod:`.untrusted`), atomic writes and output locks (:mod:`.outputs`),
and the checksums of the files a run names (:mod:`.siblings`)."""
