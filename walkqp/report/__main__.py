"""``python -m walkqp.report DIR [SCENARIO ...]``: rebuild the reports of a results folder."""

from walkqp.report.index import main

raise SystemExit(main())
