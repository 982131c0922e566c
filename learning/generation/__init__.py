"""What every generator shares: the object and its cloud, input checks, target regions, chunked
sampling, dual-arm pairing, the generated-grasps file, and ranking pairs with a classifier."""
