"""Estimation (thesis 3.3.2): complementary attitude filter, depth Kalman filter, pitot speed."""
