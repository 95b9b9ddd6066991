"""Studies of the controller: each a set of full closed-loop runs, built on biped5's
public API only (the core package never imports this subpackage).

* ``push_sweep``: the push-recovery envelope, torque x onset phase x mode (``biped5 sweep``);
* ``long_walk``: the spread of step length and period over a long walk (``biped5 long-walk``);
* ``mismatch``: the plant on a modified model, the controller on the nominal one
  (``biped5 mismatch``);
* ``bench``: NMPC speed against SLSQP and against real time (``biped5 bench``).

They share one executor (``executor``: local processes or Dask) and one set of writers
(``writers``: atomic JSON, CSV, markdown); ``cli`` registers their subcommands.
"""
