"""Tools for a real rig spread over machines: the pre-flight doctor, certificates and TLS checks. They take
settings and a session, never the whole host."""
