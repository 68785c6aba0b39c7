"""Output folders: written (:mod:`.write`: checked first, with a manifest), read back
(:mod:`.read`), and the self-contained HTML report of one (:mod:`.html_report`)."""
