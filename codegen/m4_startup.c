/* Bare-metal start-up of the exported example on a Cortex-M4F (QEMU's mps2-an386 board, or any
 * part whose flash starts at 0 and RAM at 0x20000000; the linker script m4_link.ld sets their
 * sizes). Reset: copy .data from flash, zero .bss, give the FPU access (CPACR), open the
 * semihosting channel, run main(), and report its return code to the host as the exit status
 * (semihosting SYS_EXIT_EXTENDED, ADP_Stopped_ApplicationExit). A fault exits with code 3. */
#include <stdint.h>

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack, end;
extern int main(void);
extern void initialise_monitor_handles(void);
void m4_exit(int code);
unsigned long m4_stack_used(void);

#define M4_PAINT 0xA5A5A5A5u

/* The stack's high-water mark: the free RAM between the heap's start and the stack is painted at
   reset; the stack grows down from the top of RAM, so the lowest word below which 16 painted
   words follow is as deep as it went (newlib's heap grows up from `end`, below that run). */
unsigned long m4_stack_used(void) {
  uint32_t* w = &_estack - 1;
  int run = 0;
  for (; w > &end && run < 16; --w) run = *w == M4_PAINT ? run + 1 : 0;
  return (unsigned long)((char*)&_estack - (char*)(w + 16));
}

static int semihost(int op, void* arg) {
  register int r0 __asm__("r0") = op;
  register void* r1 __asm__("r1") = arg;
  __asm__ volatile("bkpt 0xab" : "+r"(r0) : "r"(r1) : "memory");
  return r0;
}

void m4_exit(int code) {
  uint32_t args[2] = {0x20026u, (uint32_t)code};
  semihost(0x20, args);  /* SYS_EXIT_EXTENDED: the block's second word is the exit code */
  for (;;) {
  }
}

void Reset_Handler(void) {
  uint32_t *s = &_sidata, *d = &_sdata;
  while (d < &_edata) *d++ = *s++;
  for (d = &_sbss; d < &_ebss;) *d++ = 0;
  {  /* paint the free RAM below this frame (m4_stack_used) */
    uint32_t* sp;
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    for (d = &end; d < sp - 16;) *d++ = M4_PAINT;
  }
  *(volatile uint32_t*)0xE000ED88u |= 0xFu << 20;  /* CPACR: CP10 and CP11, the FPU, full access */
  __asm__ volatile("dsb\n isb");
  initialise_monitor_handles();
  m4_exit(main());
}

static void Fault_Handler(void) { m4_exit(3); }
static void Idle_Handler(void) {}
void SysTick_Handler(void) __attribute__((weak, alias("Idle_Handler")));

__attribute__((section(".isr_vector"), used)) void (*const m4_vectors[16])(void) = {
    (void (*)(void))(uintptr_t)&_estack, Reset_Handler, Fault_Handler, Fault_Handler, Fault_Handler,
    Fault_Handler, Fault_Handler, 0, 0, 0, 0, Idle_Handler, Idle_Handler, 0, Idle_Handler, SysTick_Handler};
