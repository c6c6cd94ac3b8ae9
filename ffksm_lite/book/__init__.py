"""The book's machinery, not the paper: what runs, records, judges and publishes the chapters.

Scale profiles (:mod:`~ffksm_lite.book.profiles`), the claims registry and its per-chapter data
files (:mod:`~ffksm_lite.book.claims`, ``claims/*.yaml``), what a chapter calls to record its
figures (:mod:`~ffksm_lite.book.chapter`), executing the chapters
(:mod:`~ffksm_lite.book.reproduce`, its content hashes :mod:`~ffksm_lite.book.fingerprint`, its
times :mod:`~ffksm_lite.book.runtimes`), the results table (:mod:`~ffksm_lite.book.results`), the
machine's speed (:mod:`~ffksm_lite.book.hardware`) and the HTML book
(:mod:`~ffksm_lite.book.htmlbook`, :mod:`~ffksm_lite.book.texmath`).

No chapter explains it; every chapter uses it (its profile, its claims, its metrics). The book's
pages on the measurements and the command line describe it.
"""
