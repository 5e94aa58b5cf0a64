"""The compiler's version (written into every generated module's header)."""

VERSION = "0.1.0"
