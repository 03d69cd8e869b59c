# bench/: benchmark programs that time our kernels beside peers (OpenBLAS, CLBlast) in one run.
