"""Everything that reads a result and never solves: ground reactions and joint loads
(``loads``), the physical and tracking checks (``checks``), the verdict on a running gait
(``acceptance``), gait metrics and
the one stance definition (``gait``), the comparison with measured curved running
(``comparison``, the paper's Fig. S2) and leg distances (``clearance``)."""
