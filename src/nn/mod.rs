//! Neural-network core on nalgebra: layers, graph layers, distributions and optimisers, each
//! backward pass written by hand and checked against finite differences.
