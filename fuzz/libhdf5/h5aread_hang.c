/* libhdf5 1.10.8 (Debian 12) hangs in H5Aread on h5aread_hang.h5, a mutated
 * flight dataset found by flight_dataset_fuzz: reading the root attribute
 * "format" as a variable-length string spins in the global heap
 * (H5Aread -> H5T__conv_vlen -> H5HG_read -> H5C_protect), more than 60 s of
 * CPU without sanitizers. Only HDF5 calls, no cwp code:
 *   cc h5aread_hang.c -I/usr/include/hdf5/serial \
 *      -L/usr/lib/x86_64-linux-gnu/hdf5/serial -lhdf5 && timeout 60 ./a.out h5aread_hang.h5
 */
#include <hdf5.h>
#include <stdio.h>

int main(int argc, char** argv) {
  if (argc != 2) return 2;
  H5Eset_auto2(H5E_DEFAULT, NULL, NULL);
  hid_t f = H5Fopen(argv[1], H5F_ACC_RDONLY, H5P_DEFAULT);
  hid_t a = H5Aopen(f, "format", H5P_DEFAULT);
  hid_t t = H5Tcopy(H5T_C_S1);
  H5Tset_size(t, H5T_VARIABLE);
  H5Tset_cset(t, H5T_CSET_UTF8);
  char* buf = NULL;
  herr_t r = H5Aread(a, t, &buf);
  printf("file %lld attribute %lld read %d\n", (long long)f, (long long)a, (int)r);
  return 0;
}
