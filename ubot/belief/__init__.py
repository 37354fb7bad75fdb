"""Belief-space planning over aspect transition graphs (thesis Chapters 4 and 5).

* :mod:`.atg` -- ATGs as ``networkx.MultiDiGraph``s, JSON load/save with validation,
* :mod:`.compiled` -- the compiled planning model (block transition matrices),
* :mod:`.arcube` -- the ARcube domain (Sec. 5.1-5.2) and its model sets,
* :mod:`.belief` -- the Bayes filter over aspect nodes (Eq. 4.6-4.9),
* :mod:`.tasks` -- task partitions, metrics and success tests (Sec. 4.3.3),
* :mod:`.abp` -- the Active Belief Planner (Algorithm 2, Sec. 4.3.4-4.3.5),
* :mod:`.sim` -- the ATG simulator, a random policy and the Table 5.1 experiment.
"""
