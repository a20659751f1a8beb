"""Driver maneuver anticipation: Brain4Cars (``data``, ``synthetic``, ``protocol``, ``graph``, ``env``, ``metrics``)
and the highway-env generator (the ``highway`` package). Import the submodules directly; nothing is imported here,
so the package needs neither scipy nor highway-env until a submodule that uses them is imported."""
