"""Safe exploration study (SOTER appendix B): cross-entropy training of the mountain-car policy on
the cliff env, with and without the RTA shield (`python -m hjreach.studies.shield.train`)."""
