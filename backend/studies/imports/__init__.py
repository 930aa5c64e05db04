"""Imports with a preview step, one module per job:

* ``readers``    — bytes → rows: CSV/JSON tables, zip members, ``.npy`` motions (validated by the motion core);
* ``validation`` — rows → an :class:`~backend.studies.imports.plan.ImportPlan` (reads the database, writes nothing);
* ``applying``   — a confirmed plan without problems → database rows and stored clips, in one transaction;
* ``staging``    — the upload kept between preview and confirm, bound to the session.

Accepted files (docs/design.md, "Domain model"):

* caption ranking — items are motions, candidates are captions:
  ``<item_id>.npy`` creates the item with its motion; ``.csv``/``.json`` rows ``item_id, system, caption``
  add captions to items that exist already or are created by the same import (a ``.zip`` may carry both).
* motion ranking — items are descriptions, candidates are motions:
  ``.csv``/``.json`` rows ``item_id, text`` create the items; ``<item_id>__<system>.npy`` adds a system's
  motion; ``<item_id>.npy`` is the item's ground-truth motion (the candidate of system ``ground_truth``).

Motions are ``(T, 22, 3)`` joint positions (or KIT's 21 joints) or ``(T, 263)`` HumanML3D features (251
for KIT), validated and converted by the motion core (``worker.motion``).
"""
