"""The paper's controllers and the usual baselines, behind one interface (see ``base``)."""
