"""The built-in active-touch policies (plugins of the ``tactbench.policies`` entry points):
``farthest`` (the fixed protocol), ``random``, ``uncertainty`` (next-best touch) and ``oracle``
(a ceiling that reads the ground truth, never a method)."""
