"""Command line: ``python -m ffksm_lite VERB ...`` for everything a researcher runs at scale.

The command line is a table of verbs (:data:`VERBS`, each a :class:`~ffksm_lite.cli.verbs.Verb`:
its name, help, the configs its options come from, and its handler):

* data (:mod:`ffksm_lite.cli.data`): ``collect``, ``record``, ``ingest``, ``segment``, ``export-urdf``;
* the self-model (:mod:`ffksm_lite.cli.model`): ``train``, ``evaluate``, ``ship``;
* the experiments (:mod:`ffksm_lite.cli.tasks`): ``ik``, ``plan``, ``damage``, each sized by
  ``--profile`` exactly as its chapter is;
* the rig (:mod:`ffksm_lite.rig.cli`): ``servo``;
* the book (:mod:`ffksm_lite.cli.book`): ``reproduce``, ``book``.

The table and the entry point are :mod:`ffksm_lite.cli.main`'s (``python -m ffksm_lite`` runs it).
``--help`` on each verb lists every option with its default. Errors about inputs (a URDF that does
not fit, a damaged dataset, a bad option) print one line and exit with 2.

No chapter explains it; the book's command-line page is generated from this parser.
"""
