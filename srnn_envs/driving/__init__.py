"""Driver maneuver anticipation: Brain4Cars (``data``, ``protocol``, ``graph``, ``env``, ``metrics``) and the
highway-env generator (``highway``). Import the submodules directly; nothing is imported here, so the package needs
neither scipy nor highway-env until a submodule that uses them is imported."""
