"""wenosph, the tool: the command line, the paper's reproduction and the result writers.

* :mod:`wenosph.cli` - the ``wenosph`` command (``run``, ``reproduce``, ``serve``, ``worker``);
* :mod:`wenosph.local` - ``wenosph run``: a case or study in this process, files to a folder;
* :mod:`wenosph.reproduce` - ``wenosph reproduce``: every figure and table of the paper (and the
  studies beyond it) into one folder, with a report;
* :mod:`wenosph.output` - result files (JSON, CSV, HDF5/H5MD + XDMF, PNG plots), driven by each
  problem's own description; the job service (:mod:`service`) writes through them too.

The numerics are in :mod:`engine`, the HTTP job service in :mod:`service`.
"""
