"""
What the library (``sb3_pip.pip``, ``sb3_pip.cacla``, ``sb3_pip.common``) and the lab (``sb3_pip.zoo``,
``sb3_pip.experiments``, the command line) both need, on the standard library alone: files written whole or not at
all, and the lifetimes of processes (:mod:`sb3_pip.utils.files`, :mod:`sb3_pip.utils.processes`).
"""
