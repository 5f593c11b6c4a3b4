"""What a job id looks like: the store resolves prefixes by it, the command line prints
ids by it (and imports this module alone, without the database's packages)."""

from __future__ import annotations

import re

ID_LENGTH = 36  # a uuid4's text: 32 hex digits and 4 dashes
# a shorter prefix would match most of a big table: 4 hex digits are one in 65536 ids
MIN_ID_PREFIX = 4
ID_TEXT = re.compile(r"[0-9a-f-]+")  # the characters of an id, lower case
