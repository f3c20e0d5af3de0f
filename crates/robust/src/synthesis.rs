//! Section 4.3: robust waypoint-tracking synthesis (under construction).
