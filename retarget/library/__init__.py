"""A folder of named, timed motions: one JSON file per motion, written atomically.

Location: ``$RETARGET_LIBRARY``, else ``$XDG_DATA_HOME/retarget/library``, else
``~/.local/share/retarget/library``. See :class:`Library`.
"""

from retarget.library.store import (
    ENTRY_FORMAT,
    Library,
    LibraryEntry,
    content_hash,
    default_library_dir,
    validate_name,
)

__all__ = ["ENTRY_FORMAT", "Library", "LibraryEntry", "content_hash", "default_library_dir", "validate_name"]
