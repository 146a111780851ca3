"""Friction stages that sit between a controller and the bench: the stick-slip compensation
and its pulse stage (:mod:`mpc.friction.pulse`)."""
