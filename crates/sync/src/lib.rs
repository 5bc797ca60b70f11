//! Time association: pairs the poses of two trajectories in time and turns them into
//! consecutive motion pairs `(A_i, B_i)` with their covariances.
