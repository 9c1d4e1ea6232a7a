"""Profiles (extends, validation, typed accessors), the installed plugins (pluggy), worlds as pure geometry and
the Zenoh settings a profile makes."""
