"""The fifth task, ``graph``: a user's own st-graph and data, with no library code.

A folder ``DIR/graph.json`` (the graph file of :meth:`srnn_envs.stgraph.STGraph.from_json`) plus
``DIR/sequences/NAME.npz`` (one file per sequence) and an optional ``DIR/splits.json`` is a task:
``gymnasium.make("srnn/GraphSequence-v0", data=DIR)`` plays it, ``srnn train|evaluate|data check --task graph
--data DIR`` trains and scores predictors on it. The rooms: :mod:`.data` (the folder format and its errors),
:mod:`.graph` (the st-graph, read from graph.json), :mod:`.protocol` (splits and test windows), :mod:`.env` (task and
env), :mod:`.metrics` (scoring), :mod:`.synthetic` (the shipped example folder and the generator that wrote it).
"""
