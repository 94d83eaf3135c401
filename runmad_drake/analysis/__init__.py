"""Everything that reads a result and never solves: ground reactions and joint loads
(``loads``), the physical, running-gait and tracking checks (``checks``), gait metrics and
the one stance definition (``gait``), the comparison with measured curved running
(``comparison``, the paper's Fig. S2) and leg distances (``clearance``)."""
