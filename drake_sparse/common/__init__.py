"""Layer 1, the base: what every other layer speaks.

- ``spec``: the vocabulary (norm names, actuator sets, ``DesignSpec``);
- ``errors``: the one error hierarchy
  (:class:`~drake_sparse.common.errors.DrakeSparseError`);
- ``codec``: JSON encoding of numbers and arrays, fingerprints;
- ``files``: files written atomically;
- ``untrusted``: bounded reads of user files, strict JSON, safe text;
- ``executor``: independent tasks serially, on a process pool or on Dask;
- ``interrupt``: the supervisor around long work (signals, heartbeat,
  workers that die with their parent);
- ``resources``: the data files shipped with the package.

May import: the standard library, numpy, scipy, pydrake; nothing else of
drake_sparse.
"""
