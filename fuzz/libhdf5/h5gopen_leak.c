/* libhdf5 1.10.8 (Debian 12) leaks 56 bytes in its own calls on
 * h5gopen_leak.h5, a mutated flight dataset found by flight_dataset_fuzz:
 * H5Gopen2 of /trajectories fails, and LeakSanitizer reports memory allocated
 * inside libhdf5 after the file is closed. Only HDF5 calls, no cwp code:
 *   clang -fsanitize=address h5gopen_leak.c -I/usr/include/hdf5/serial \
 *      -L/usr/lib/x86_64-linux-gnu/hdf5/serial -lhdf5 && ./a.out h5gopen_leak.h5
 */
#include <hdf5.h>
#include <stdio.h>

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
  hid_t f = H5Fopen(argv[1], H5F_ACC_RDONLY, H5P_DEFAULT);
  hid_t g = H5Gopen2(f, "/trajectories", H5P_DEFAULT);
  printf("file %lld group %lld\n", (long long)f, (long long)g);
  if (g >= 0) H5Gclose(g);
  H5Fclose(f);
  return 0;
}
