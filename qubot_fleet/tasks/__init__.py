"""What a task asks for and what it reports: one typed model per task kind with every
parameter, its default and its help text (`params.py`), and one per kind for its result
(`results.py`), the one owner of those facts.

It sits below both `robot/` (whose executors receive the params and build the results)
and `contract/` (which carries both on the wire), so neither needs the other; it imports
pydantic and `learning.base` (the algorithm names) only.
"""
